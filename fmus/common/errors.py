"""Exceptions of the FMI-free model code."""


class ParameterError(ValueError):
    """A parameter value or set of values the model cannot use.

    The message always names the parameter(s) and the allowed range, e.g.
    ``"'M[1,1]' = -3 kg: must be > 0"``."""


class InputError(ValueError):
    """A non-finite or out-of-range input value given to a model step."""
