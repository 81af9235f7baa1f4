"""The world: what sees the truth. The plant FMU adapter, the sensor models, the reference and atmosphere.

Only the master (``cosim.master.loop``), the metrics and the recorder read what these produce directly; the flight
software (``controllers``) receives sensor fixes and returns thrust.
"""
