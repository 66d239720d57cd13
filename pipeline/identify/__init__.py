"""Direct identification: what the bench's logged data measure alone, with no model fit.

The force sensor's end stops (pressure gains and offset), the masses, the pressure
sensors' lag, the friction map and the model's friction law fitted to it, the stall
holds, and the tank's heat transfer from its closed-volume cooling. ``eer identify``
writes them to ``identify.json`` and ``friction_map.csv``; the fit holds them.
"""
