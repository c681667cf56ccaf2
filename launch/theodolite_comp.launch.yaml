# The three nodes under one namespace with one parameter file (YAML launch):
#   ros2 launch theodolite_comp theodolite_comp.launch.yaml namespace:=ship2 \
#       params_file:=/path/ship2.yaml
# The file's node sections (/**/fusion_node: ...) apply under any namespace.
# To start only some of the nodes, use theodolite_comp.launch.py (nodes:=...).
launch:
  - arg:
      name: namespace
      default: ""
  - arg:
      name: params_file
      default: "$(find-pkg-share theodolite_comp)/config/theodolite_comp.yaml"
  - node:
      pkg: theodolite_comp
      exec: fusion_node
      name: fusion_node
      namespace: "$(var namespace)"
      output: screen
      param:
        - from: "$(var params_file)"
  - node:
      pkg: theodolite_comp
      exec: calibration_node
      name: calibration_node
      namespace: "$(var namespace)"
      output: screen
      param:
        - from: "$(var params_file)"
  - node:
      pkg: theodolite_comp
      exec: compensation_node
      name: compensation_node
      namespace: "$(var namespace)"
      output: screen
      param:
        - from: "$(var params_file)"
