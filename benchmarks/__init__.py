"""dpefe's benchmarks (``dpefe bench``): speed and memory, printed as medians with their spread and as ratios
against baselines measured in the same run. Nothing is asserted; the figures belong in notes, not in tests.

Installed as ``dpefe._bench``; each section is a module: :mod:`.stepping` (agent-steps per second, memory, whole
episodes), :mod:`.planning` (plans against the horizon and the number of states, against a loop transcription of
the recursion and against classical and sophisticated inference) and :mod:`.peers` (pymdp, when installed).
"""

from .main import main

__all__ = ["main"]
