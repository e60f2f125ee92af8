"""The virtual rig: a nonlinear two-spool engine on a bench, its controller, sensors and faults."""
