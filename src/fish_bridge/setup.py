from setuptools import find_packages, setup

package_name = 'fish_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'docs/protocol.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fish robot control maintainers',
    maintainer_email='fish-robot@example.org',
    description="Coil on-time commands to the robot's serial radio: COBS/CRC-16 wire protocol, acknowledged "
                'and retried link with watchdog and e-stop (bridge_node), and a robot-side emulator on a pty '
                '(robot_emulator).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bridge_node = fish_bridge.bridge_node:main',
        ],
    },
)
