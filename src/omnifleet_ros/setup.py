from glob import glob

from setuptools import find_packages, setup

package_name = 'omnifleet_ros'

# Executables for `ros2 run omnifleet_ros <exe>`: each is a module with a main().
NODES = {
    'dashboard': 'omnifleet_ros.dashboard:main',
    'mock_bridge': 'omnifleet_ros.mock_bridge:main',
    'localization': 'omnifleet_ros.localization_node:main',
    'navigate_server': 'omnifleet_ros.navigate_server:main',
    'fleet_planner': 'omnifleet_ros.fleet_planner:main',
    'dock_coordinator': 'omnifleet_ros.dock_coordinator:main',
    'task_dispatcher': 'omnifleet_ros.task_dispatcher:main',
    'recorder': 'omnifleet_ros.recorder:main',
    'bridge': 'omnifleet_ros.bridge:main',
    'contact_watch': 'omnifleet_ros.contact_watch:main',
    'omnifleet': 'omnifleet_ros.cli:main',
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['web/*', 'fastdds_fleet.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/web', glob('omnifleet_ros/web/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='omnifleet maintainers',
    maintainer_email='maintainers@omnifleet.dev',
    description='ROS 2 nodes and command line of omnifleet.',
    license='Apache-2.0',
    entry_points={'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]},
)
