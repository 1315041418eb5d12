"""Evaluates launch/edge_servo.launch.py without `launch` and `launch_ros`, which are not on PyPI.

    launch_check.py LAUNCH_FILE [name:=value ...]

Loads the launch file as `ros2 launch` does (a module whose generate_launch_description() is
called), with small stand-ins for the parts of launch and launch_ros the file uses
(LaunchDescription, DeclareLaunchArgument, OpaqueFunction, LaunchConfiguration and
launch_ros.actions.Node), then builds each node's command line the way launch_ros's Node does in
Jazzy: the executable from ament_index (<prefix>/lib/<package>/<executable>), `arguments`,
`--ros-args` + `ros_arguments`, then `--ros-args -r __node:=NAME` and `--params-file FILE` for
each parameter file, in order, a dict being written to a temporary file under `/**`
(launch_ros/actions/node.py, jazzy). Prints a JSON list of {name, package, executable, cmd,
params_files}. Needs AMENT_PREFIX_PATH with the install (a sourced setup.bash).
"""

import importlib.util
import json
import os
import pathlib
import sys
import tempfile
import types

import yaml
from ament_index_python.packages import get_package_prefix


class LaunchContext:
    def __init__(self, overrides):
        self.overrides = overrides
        self.launch_configurations = {}


class LaunchDescription:
    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])

    def add_action(self, action):
        self.entities.append(action)


class DeclareLaunchArgument:
    def __init__(self, name, *, default_value=None, description='', choices=None):
        self.name, self.default_value, self.choices = name, default_value, choices


class OpaqueFunction:
    def __init__(self, *, function, args=None, kwargs=None):
        self.function, self.args, self.kwargs = function, args or [], kwargs or {}


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.name, self.default = variable_name, default

    def perform(self, context):
        if self.name in context.launch_configurations:
            return context.launch_configurations[self.name]
        if self.default is not None:
            return self.default
        raise KeyError(f"launch configuration '{self.name}' does not exist")


# launch_ros.actions.Node's own keywords (jazzy) and those of launch's ExecuteProcess.
NODE_KEYWORDS = {'executable', 'package', 'name', 'namespace', 'exec_name', 'parameters',
                 'remappings', 'ros_arguments', 'arguments'}
EXECUTE_PROCESS_KEYWORDS = {'output', 'emulate_tty', 'respawn', 'respawn_delay', 'cwd', 'env',
                            'additional_env', 'sigterm_timeout', 'sigkill_timeout', 'shell',
                            'on_exit', 'prefix', 'log_cmd', 'output_format', 'cached_output'}


class Node:
    def __init__(self, **kwargs):
        unknown = set(kwargs) - NODE_KEYWORDS - EXECUTE_PROCESS_KEYWORDS
        if unknown:
            raise TypeError(f'Node() got unexpected keyword arguments {sorted(unknown)}')
        if 'executable' not in kwargs:
            raise TypeError("Node() missing required keyword argument 'executable'")
        self.kwargs = kwargs


def install_stand_ins():
    launch = types.ModuleType('launch')
    launch.LaunchDescription = LaunchDescription
    launch.LaunchContext = LaunchContext
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = DeclareLaunchArgument
    actions.OpaqueFunction = OpaqueFunction
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = LaunchConfiguration
    launch.actions, launch.substitutions = actions, substitutions
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = Node
    launch_ros.actions = ros_actions
    sys.modules.update({
        'launch': launch, 'launch.actions': actions, 'launch.substitutions': substitutions,
        'launch_ros': launch_ros, 'launch_ros.actions': ros_actions,
    })


def node_command(node, tmpdir):
    k = node.kwargs
    package, executable = k.get('package'), k['executable']
    if package is not None:
        exe = os.path.join(get_package_prefix(package), 'lib', package, executable)
        if not os.path.isfile(exe):
            raise FileNotFoundError(f"executable '{executable}' not found in package '{package}'")
    else:
        exe = executable
    cmd = [exe] + list(k.get('arguments') or [])
    if k.get('ros_arguments') is not None:
        cmd += ['--ros-args'] + list(k['ros_arguments'])
    cmd += ['--ros-args']
    if k.get('name') is not None:
        cmd += ['-r', f"__node:={k['name']}"]
    if k.get('namespace') is not None:
        ns = k['namespace']
        cmd += ['-r', f"__ns:={ns if ns.startswith('/') else '/' + ns}"]
    files = []
    for p in k.get('parameters') or []:
        if isinstance(p, dict):
            fd, path = tempfile.mkstemp(prefix='launch_params_', dir=tmpdir)
            with os.fdopen(fd, 'w') as h:
                yaml.dump({'/**': {'ros__parameters': p}}, h, default_flow_style=False)
        elif isinstance(p, (str, pathlib.Path)):
            path = str(p)
            if not os.path.isfile(path):
                # launch_ros warns and leaves the file out.
                print(f'launch_check: parameter file path is not a file: {path}', file=sys.stderr)
                continue
        else:
            raise TypeError(f'invalid parameters entry {p!r}')
        files.append(path)
        cmd += ['--params-file', path]
    for src, dst in k.get('remappings') or []:
        cmd += ['-r', f'{src}:={dst}']
    return {'name': k.get('name'), 'package': package, 'executable': executable, 'cmd': cmd,
            'params_files': files}


def evaluate(entities, context, tmpdir, out):
    for e in entities:
        if isinstance(e, DeclareLaunchArgument):
            value = context.overrides.get(e.name, e.default_value)
            if value is None:
                raise ValueError(f"launch argument '{e.name}' has no value and no default")
            if e.choices is not None and value not in e.choices:
                raise ValueError(f"launch argument '{e.name}': '{value}' not in {e.choices}")
            context.launch_configurations[e.name] = value
        elif isinstance(e, OpaqueFunction):
            evaluate(e.function(context, *e.args, **e.kwargs) or [], context, tmpdir, out)
        elif isinstance(e, Node):
            out.append(node_command(e, tmpdir))
        else:
            raise TypeError(f'launch_check cannot evaluate {e!r}')


def main():
    if len(sys.argv) < 2:
        sys.exit('usage: launch_check.py LAUNCH_FILE [name:=value ...]')
    path = sys.argv[1]
    overrides = {}
    for arg in sys.argv[2:]:
        name, sep, value = arg.partition(':=')
        if not sep:
            sys.exit(f"launch arguments are name:=value, not '{arg}'")
        overrides[name] = value
    install_stand_ins()
    spec = importlib.util.spec_from_file_location('edge_servo_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    if not isinstance(description, LaunchDescription):
        sys.exit(f'generate_launch_description() returned {description!r}')
    context = LaunchContext(overrides)
    unknown = set(overrides) - {e.name for e in description.entities
                                if isinstance(e, DeclareLaunchArgument)}
    if unknown:
        sys.exit(f'unknown launch arguments {sorted(unknown)}')
    out = []
    evaluate(description.entities, context, tempfile.mkdtemp(prefix='edge_servo_launch_'), out)
    print(json.dumps(out))


if __name__ == '__main__':
    main()
