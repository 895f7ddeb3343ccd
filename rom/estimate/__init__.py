"""What a reduced answer knows of its own error: the error measures and targets, the online
indicator, the calibrated error model, the training envelope and the trust verdict."""
