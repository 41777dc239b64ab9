"""The verdict layer: the validity gate, calibrated probabilities, running evidence and the verdicts
(window, vehicle, log; MISMATCH). Pure numpy over the classifier's losses; see docs/verdicts.md."""
