# maxloop's package build (meson-python): `pip install .` and the editable install of `make venv`.
#
# One import name, maxloop: the design's folders are mapped into it here, not moved
#   maxloop/ -> maxloop   core/ -> maxloop.core   binding/ -> maxloop.firmware
#   sim/ -> maxloop.sim   host/ -> maxloop.host
# and the C it needs is compiled into it: the firmware's host library
# (maxloop/firmware/libmaxloop.so, from firmware/src + firmware/bsp/host; each `Firmware`
# loads a private copy of it) and the engine's (maxloop/sim/native/libmaxloop_sim.so, from
# sim/native). The firmware's sources ship too, as maxloop/firmware/src/ and bsp/ (the Python
# reads params_list.h; the staleness check hashes them). Compiler flags: firmware/bsp/host/cflags.txt
# and sim/native/cflags.txt, read by the Makefile too.
#
# The source lists come from core/source_hash.py (every .c of the folders it names). A .c file
# added to one of those folders is compiled once meson reconfigures: `make lib` does that, and
# until then the library is refused as stale (its source hash no longer matches).
# The sanitizer builds, the PIC image and the gpsim shim stay Makefile targets (build/).
project('maxloop', 'c', meson_version: '>= 1.1.0',
        default_options: ['buildtype=plain', 'b_ndebug=false', 'warning_level=0'])

fs = import('fs')
py = import('python').find_installation(pure: false)
pkg = py.get_install_dir() / 'maxloop'
root = meson.project_source_root()
hash_script = files('core/source_hash.py')

# ---- the Python: each folder installed whole (new modules are seen without a reconfigure) ----
pycache = run_command(py, '-c', '''
import pathlib, sys
root = pathlib.Path(sys.argv[1])
for folder in sys.argv[2:]:
    print("\n".join(sorted(str(p.relative_to(root / folder)) for p in (root / folder).rglob("__pycache__"))))
''', root, 'maxloop', 'core', 'binding', 'sim', 'host', check: true).stdout().split()
foreach folder, dest : {'maxloop': pkg, 'core': pkg / 'core', 'binding': pkg / 'firmware',
                        'sim': pkg / 'sim', 'host': pkg / 'host'}
  install_subdir(folder, install_dir: dest, strip_directory: true,
                 exclude_directories: ['__pycache__'] + pycache)
endforeach
# the firmware's C beside its binding: maxloop/firmware/src/, maxloop/firmware/bsp/ (the same
# layout as the checkout's, so that one source list serves both; core/source_hash.py)
install_subdir('firmware', install_dir: pkg / 'firmware', strip_directory: true)

# ---- the C libraries ---------------------------------------------------------------------------
libraries = {
  'firmware': {'lib': 'maxloop', 'dest': pkg / 'firmware', 'flags': 'firmware/bsp/host/cflags.txt',
               'inc': ['firmware/src', 'firmware/bsp/host'], 'link': []},
  'engine': {'lib': 'maxloop_sim', 'dest': pkg / 'sim' / 'native', 'flags': 'sim/native/cflags.txt',
             'inc': ['sim/native', 'firmware/src'], 'link': ['-lm']},
}
foreach name, lib : libraries
  srcs = run_command(py, hash_script, '--list', name, root, check: true).stdout().split()
  hashed = run_command(py, hash_script, '--sources', name, root, check: true).stdout().split()
  stamp = custom_target(name + '_source_hash', input: hashed, output: name + '_source_hash.c',
                        command: [py, hash_script, '--write', name, root, '@OUTPUT@', '@INPUT@'])
  shared_module(lib['lib'], srcs, stamp, name_prefix: 'lib', name_suffix: 'so',
                c_args: fs.read(lib['flags']).strip().split(), include_directories: lib['inc'],
                link_args: lib['link'], implicit_include_directories: false,
                install: true, install_dir: lib['dest'])
endforeach
