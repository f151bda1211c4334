"""Build script of the srm_stand ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'srm_stand'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed', 'data/*.yaml', 'data/**/*.yaml', 'data/*.csv', 'data/*.msg']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='srm-stand maintainers',
    maintainer_email='maintainers@srm-stand.dev',
    description=(
        'Replay, synthetic firings, DAQ import and MCAP recording for solid-rocket-motor test stands.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'replay_node = srm_stand.replay_node:main',
            'acquire_node = srm_stand.acquire_node:main',
            'recorder_node = srm_stand.recorder_node:main',
            'foxglove_bridge_node = srm_stand.foxglove_bridge_node:main',
            'srm = srm_stand.cli:main',
        ],
    },
)
