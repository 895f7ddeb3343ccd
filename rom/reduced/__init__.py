"""The reduced model online: per-point operators, Newton in the reduced space, the steps in
time (diffrax), the model that answers a history, its fields, its exported solve."""
