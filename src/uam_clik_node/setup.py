"""ament_python package uam_clik_node (built by colcon; see scripts/setup.sh)."""
from setuptools import find_packages, setup

package_name = 'uam_clik_node'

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
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='UAM SIL maintainers',
    maintainer_email='uam-sil@example.com',
    description='UAM SIL CLIK reference node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'clik_node = uam_clik_node.clik_node:main',
        ],
    },
)
