from setuptools import find_packages, setup

package_name = 'fish_emulation'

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
    description='Stand-ins for the lab hardware: robot firmware emulator on a pty, synthetic overhead camera.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'robot_emulator = fish_emulation.robot_emulator:main',
            'render_camera = fish_emulation.render_camera:main',
            'camera_emulator = fish_emulation.camera_emulator:main',
        ],
    },
)
