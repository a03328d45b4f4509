from setuptools import find_packages, setup

package_name = 'fish_ilc'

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
    description='Imitation-learning controller (ILC): G-MPC demonstrations, BC and DAgger training, ilc_node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ilc_node = fish_ilc.ilc_node:main',
            'train_ilc = fish_ilc.train:main',
        ],
    },
)
