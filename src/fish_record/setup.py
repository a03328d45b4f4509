from setuptools import find_packages, setup

package_name = 'fish_record'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='fish robot control maintainers',
    maintainer_email='fish-robot@example.org',
    description='Recording and replay (rosbag2 through rosbags), excitation for data collection, '
                'bag -> transition data set, run reports.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = fish_record.recorder_node:main',
            'player_node = fish_record.player_node:main',
            'excitation_node = fish_record.excitation_node:main',
            'bag_to_dataset = fish_record.bag_dataset:main',
            'report_run = fish_record.report:main',
        ],
    },
)
