"""Training over what-if histories: the fit, the greedy, the whole pipeline of the main job
(train, calibrate, cross-validate) and the validation on histories not trained on."""
