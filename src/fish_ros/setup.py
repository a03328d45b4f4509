from setuptools import find_packages, setup

package_name = 'fish_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),

    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fish robot control maintainers',
    maintainer_email='fish-robot@example.org',
    description='The ROS layer the nodes share: node runner, message conversions, the controller shell.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [

        ],
    },
)
