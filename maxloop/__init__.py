"""maxloop: firmware-in-the-loop testbed for Max, a passive dynamic walker with a bisecting hip.

One import name for the project's Python. The folders stay where the design puts them and the
build maps them into this package (pyproject.toml):

    maxloop.core       core/      errors, the parameter-file reader
    maxloop.firmware   binding/   the firmware library's binding (host build and PIC image)
    maxloop.sim        sim/       the plant, the co-simulation loop, the studies
    maxloop.host       host/      the PC side: telemetry, link, reports, the command line
"""
