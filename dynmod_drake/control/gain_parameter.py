"""A block's gains as one numeric parameter of its Context, by name, so
that one diagram serves a study over them with a context per cell."""
import numpy as np
from pydrake.systems.framework import BasicVector, NumericParameterIndex


class GainParameter:
    """Named gains (each a vector, a scalar as one entry) of ``system`` as
    one numeric parameter; the values given are the default context's.
    ``ticket`` is the parameter's dependency ticket (for the prerequisites
    of what reads it)."""

    def __init__(self, system, **gains):
        values, self._slices, k = [], {}, 0
        for name, value in gains.items():
            v = np.atleast_1d(np.asarray(value, float)).ravel()
            self._slices[name] = slice(k, k + v.size)
            values.append(v)
            k += v.size
        self.index = system.DeclareNumericParameter(BasicVector(np.concatenate(values)))
        self.ticket = system.numeric_parameter_ticket(NumericParameterIndex(self.index))

    def vector(self, context, name):
        """The gain ``name`` in ``context`` (a read-only view)."""
        return context.get_numeric_parameter(self.index).value()[self._slices[name]]

    def scalar(self, context, name):
        """The gain ``name`` (one entry) in ``context`` as a float."""
        return float(self.vector(context, name)[0])

    def set(self, context, **gains):
        """Write gains (already checked) into ``context``."""
        values = context.get_mutable_numeric_parameter(self.index).get_mutable_value()
        for name, value in gains.items():
            values[self._slices[name]] = np.atleast_1d(np.asarray(value, float)).ravel()
