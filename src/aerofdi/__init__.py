"""aerofdi: physics-guided sensor fault diagnosis for aeroengine test rigs."""

__version__ = "0.1.0"
