"""Making and judging models on simulated data: recipes and plans, training data, the training
loop, evaluation and calibration fitting. The only part of the tool that reaches the simulator."""
