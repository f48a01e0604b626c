"""The firmware library as Python sees it: the ctypes binding of build/host/libmaxloop.so."""
