"""MDLg trajectory transport from Python.

``encode(t, q, tol)`` turns a joint trajectory (numpy arrays) into the CAN-FD
frames an MDLg master sends, with a guaranteed maximum error at every sample;
``decode(frames, t)`` rebuilds the trajectory from frames (or a candump log)
at any times, as a joint drive does.
"""

from ._mdlg import Stream, decode, encode, read_candump

__all__ = ["Stream", "decode", "encode", "read_candump"]
