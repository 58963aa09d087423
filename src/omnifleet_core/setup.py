from setuptools import find_packages, setup

package_name = 'omnifleet_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['config/*.yaml', 'data/*', 'maps/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='omnifleet maintainers',
    maintainer_email='maintainers@omnifleet.dev',
    description='Pure-Python core of omnifleet: kinematics, control, planning, protocol, simulation.',
    license='Apache-2.0',
)
