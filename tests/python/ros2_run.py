"""`ros2 run PACKAGE EXECUTABLE [ARGS...]` without ros2cli (which is not on PyPI): finds the
executable the way ros2run does (ament_index get_package_prefix(PACKAGE), then the executable
file named EXECUTABLE under <prefix>/lib/PACKAGE) and runs it in this process (exec, so signals
reach the node directly; ros2 run starts it as a child and forwards SIGINT). The path it runs
goes to stderr first. Needs a sourced <install>/setup.bash (AMENT_PREFIX_PATH).
"""

import os
import sys

from ament_index_python.packages import PackageNotFoundError, get_package_prefix


def executable_path(package, executable):
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        sys.exit(f'Package not found: {package}')
    base = os.path.join(prefix, 'lib', package)
    found = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = [d for d in dirnames if not d.startswith('.')]
        for name in filenames:
            path = os.path.join(dirpath, name)
            if name == executable and os.access(path, os.X_OK):
                found.append(path)
    if not found:
        sys.exit(f'No executable found: {executable} in {base}')
    if len(found) > 1:
        sys.exit(f'Multiple executables found: {found}')
    return found[0]


def main():
    if len(sys.argv) < 3:
        sys.exit('usage: ros2_run.py PACKAGE EXECUTABLE [ARGS...]')
    path = executable_path(sys.argv[1], sys.argv[2])
    print(f'ros2_run: {path}', file=sys.stderr, flush=True)
    os.execv(path, [path] + sys.argv[3:])


if __name__ == '__main__':
    main()
