"""The real robot's side: the Open Interface codec (``oi``) and the serial link (``link``).

``oi`` is pure (bytes in, values out); ``link`` is the only module that imports pyserial.
"""
