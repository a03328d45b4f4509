from setuptools import find_packages, setup

package_name = 'fish_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    package_data={package_name: ['data/*.npz', 'data/*.pt']},
    zip_safe=False,
    maintainer='fish robot control maintainers',
    maintainer_email='fish-robot@example.org',
    description='ROS-free core: units, frames, path and GetRef, the FDM and its trainer, metrics, plots.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'train_fdm = fish_core.fdm_train:main'
        ],
    },
)
