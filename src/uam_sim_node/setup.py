"""ament_python package uam_sim_node (built by colcon; see scripts/setup.sh)."""
from glob import glob
from setuptools import find_packages, setup

package_name = 'uam_sim_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'tests', 'tests.*']),
    data_files=[
        # ament index marker: lets ament_index_python find the package
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # the nodes uam_container can host (uam_runtime.container.registered_nodes)
        ('share/ament_index/resource_index/uam_nodes', ['resource/uam_nodes/' + package_name]),
        # launch files for full ROS 2 installs (ros2 launch uam_sim_node ...)
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='UAM SIL maintainers',
    maintainer_email='uam-sil@example.com',
    description='UAM SIL plant node and /clock master.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = uam_sim_node.sim_node:main',
        ],
    },
)
