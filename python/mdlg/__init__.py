"""MDLg trajectory transport from Python.

``encode(t, q, tol)`` turns a joint trajectory (numpy arrays) into the CAN-FD
frames an MDLg master sends, with a guaranteed maximum error at every sample;
``decode(frames, t)`` rebuilds the trajectory from frames (or a candump log)
at any times, as a joint drive does; ``compare(t, q, tols)`` measures MDLg
against the baselines (the rows of ``mdlg compare``).
"""

from ._mdlg import Stream, compare, decode, encode, read_candump

__all__ = ["Stream", "compare", "decode", "encode", "read_candump"]
