from setuptools import find_packages, setup

package_name = 'fish_gmpc'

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
    description='Gradient-based MPC (G-MPC) through the learned FDM, its node, and the path publisher.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gmpc_node = fish_gmpc.gmpc_node:main',
            'path_publisher = fish_gmpc.path_publisher:main'
        ],
    },
)
