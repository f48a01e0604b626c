"""The firmware library as Python sees it: the ctypes binding of the host library (maxloop/firmware/libmaxloop.so), the PIC image in gpsim."""
