"""Residual-based sensor fault diagnosis: labelled windows, one classifier per sensor, metrics, reconstruction.

windows        residual windows and their labels (the straddle and drift rules)
injection      open-loop fault injection into recordings without labels
cnn            the LeNet-style 1-D CNN (PGNN-CNN), its training and its files
svm            the RBF SVM baseline (PGNN-SVM)
metrics        Eq. 18 over a confusion matrix
plots          confusion matrix, PCA and t-SNE figures
reconstruction window decisions to samples; faulty readings replaced by predictions
"""
