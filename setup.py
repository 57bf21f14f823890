from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_attitude_sim'

setup(
    name=package_name,
    version='0.4.0',
    packages=find_packages(include=[package_name, package_name + '.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.rviz')
         + glob('config/*.xml')),
        ('share/' + package_name + '/config/vehicles', glob('config/vehicles/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad_attitude_sim maintainers',
    maintainer_email='maintainers@quad-attitude-sim.example.com',
    description='Quadrotor attitude dynamics (Euler equations, RK4) as a ROS 2 node',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'attitude_sim = quad_attitude_sim.ros.attitude_sim:main',
            'attitude_controller = quad_attitude_sim.ros.attitude_controller:main',
            'attitude_estimator = quad_attitude_sim.ros.attitude_estimator:main',
            'fleet_sim = quad_attitude_sim.ros.fleet_sim:main',
            'study = quad_attitude_sim.cli.study:main',
            'scenario = quad_attitude_sim.ros.scenario:main',
            'demo = quad_attitude_sim.cli.demo:main',
            'record = quad_attitude_sim.ros.record:main',
        ],
    },
)
