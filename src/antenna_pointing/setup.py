"""ament_python setup for colcon users (`colcon build`, then `ros2 run antenna_pointing <node>`).

python-control, slycot, sgp4 (TLE targets), pyerfa (astrometry), palpy (refraction) and mcap
(recordings) are not rosdep keys: `pip install "control>=0.10" slycot sgp4 pyerfa palpy
"mcap>=1.6"` on the host (mcap 1.6 has Writer.flush(), the recorder's 2-s flush).
"""
from glob import glob

from setuptools import find_packages, setup

package_name = 'antenna_pointing'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/params', glob('params/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='antenna_pointing developers',
    maintainer_email='antenna-pointing@example.org',
    description='Antenna pointing nodes after Gawronski, Modeling and Control of Antennas and Telescopes',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'velocity_loop_plant = antenna_pointing.nodes.velocity_loop_plant:main',
            'position_controller = antenna_pointing.nodes.position_controller:main',
            'trajectory_predict = antenna_pointing.nodes.trajectory_predict:main',
            'wind_disturbance = antenna_pointing.nodes.wind_disturbance:main',
            'rf_sensor = antenna_pointing.nodes.rf_sensor:main',
            'tlc_lookup = antenna_pointing.nodes.tlc_lookup:main',
            'antenna-pointing = antenna_pointing.cli:main',
        ],
    },
)
