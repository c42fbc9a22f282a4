"""vsc: model, simulate and feedback-linearize robot arms with variable joint stiffness."""

__version__ = "0.1.0"
