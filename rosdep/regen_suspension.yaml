# rosdep keys of regen_suspension's package.xml that rosdistro's rosdep/python.yaml does not
# define (the others are rosdistro's). Add this file to rosdep's sources, then update:
#   echo "yaml file://$PWD/rosdep/regen_suspension.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-regen-suspension.list
#   rosdep update && rosdep install --from-paths src --ignore-src -y
python3-zstandard:
  debian: [python3-zstandard]
  ubuntu: [python3-zstandard]
  fedora: [python3-zstandard]
python3-lz4:
  debian: [python3-lz4]
  ubuntu: [python3-lz4]
  fedora: [python3-lz4]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
  fedora:
    pip:
      packages: [pyarrow]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
  fedora:
    pip:
      packages: [numba]
