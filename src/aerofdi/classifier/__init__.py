"""Residual-based sensor fault diagnosis: labelled windows, one classifier per sensor, metrics, reconstruction.

residuals      residual frames of every split from any predictor (the stage's and the studies' rule)
windows        residual windows and their labels (the straddle and drift rules)
injection      open-loop fault injection into recordings without labels
augment        sign-symmetric training windows (circuit faults aside)
cnn            the LeNet-style 1-D CNN (PGNN-CNN), its prediction and its files (torch only)
training       the CNN's training with Lightning and its temperature
svm            the RBF SVM baseline (PGNN-SVM)
features       handcrafted window features
forest         the random forest on them (PGNN-RF)
kalman         the bank of steady-state Kalman filters on the linear model: the reference detector
metrics        Eq. 18 over a confusion matrix
plots          confusion matrix, PCA and t-SNE figures
reconstruction window decisions to samples; faulty readings replaced by predictions
"""
