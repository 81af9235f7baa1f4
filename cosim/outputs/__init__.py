"""The outputs: what a run leaves behind, computed from the master's step records and series.

- :mod:`cosim.outputs.metrics` (the judged windows and bounds in :mod:`cosim.outputs.judging`), ``metrics.json``;
- :mod:`cosim.outputs.identification_report`, :mod:`cosim.outputs.drag_tracking`: what identification learned;
- :mod:`cosim.outputs.events`: the scenario's windows of time and the key events;
- :mod:`cosim.outputs.recording` (layout :mod:`cosim.outputs.recording_layout`, measured facts
  :mod:`cosim.outputs.recording_summary`) and :mod:`cosim.outputs.render`: the Rerun recording and its screenshots;
- :mod:`cosim.outputs.series_io`, :mod:`cosim.outputs.report`, :mod:`cosim.outputs.figures`: the saved series and
  the static report;
- :mod:`cosim.outputs.output`, :mod:`cosim.outputs.saving`: the run folder and how a run's files end.
"""
