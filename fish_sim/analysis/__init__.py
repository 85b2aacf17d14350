"""Analysis of recorded runs: bag -> arrays -> oscillation cycles -> CSV, JSON and figures."""
from __future__ import annotations

from fish_sim.analysis.cycles import Analysis, analyze_recording
from fish_sim.analysis.loader import ParameterChange, Recording, load_recording
from fish_sim.analysis.outputs import write_outputs

__all__ = ['Analysis', 'ParameterChange', 'Recording', 'analyze_recording', 'load_recording',
           'write_outputs']
