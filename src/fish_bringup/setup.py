import glob

from setuptools import find_packages, setup

package_name = 'fish_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/params', glob.glob('params/*.yaml') + ['params/fastdds_localhost.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='fish robot control maintainers',
    maintainer_email='fish-robot@example.org',
    description='The graphs as data, their runner, the start scripts and the shipped params files.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'run_sim = fish_bringup.sim:main',
            'run_real = fish_bringup.real:main',
            'run_collect = fish_bringup.collect:main',
        ],
    },
)
