from setuptools import find_packages, setup

package_name = 'fish_tracker'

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
    description="Overhead-camera tracker: ArUco marker detection refined by pattern alignment, pixel->tank "
                "calibration, a constant-velocity Kalman filter, tracker_node publishing the robot's Odometry, "
                "and a synthetic overhead camera for tests and benchmarks.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tracker_node = fish_tracker.tracker_node:main',
            'calibrate_camera = fish_tracker.calibrate_camera:main',
        ],
    },
)
