"""The estimators: the paper's interval estimator, the Kalman filter, the stream alignment.

Plain numpy and numba, no ROS; they import only the models' units and checks.
"""
