"""ament_python package uam_runtime (built by colcon; see scripts/setup.sh)."""
from setuptools import find_packages, setup

package_name = 'uam_runtime'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'tests', 'tests.*']),
    data_files=[
        # ament index marker: lets ament_index_python find the package
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='UAM SIL maintainers',
    maintainer_email='uam-sil@example.com',
    description='UAM SIL node runtime: codecs, tick sync, parameters, executor, container.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'uam_container = uam_runtime.container:main',
        ],
    },
)
