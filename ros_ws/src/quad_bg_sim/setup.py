from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_bg_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config/graphs', glob('config/graphs/*.yaml')),
        ('share/' + package_name + '/config/studies', glob('config/studies/*.yaml')),
        ('share/' + package_name + '/rviz', glob('config/rviz/*.rviz')),
        ('share/' + package_name + '/foxglove', glob('config/foxglove/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad_bg_sim maintainers',
    maintainer_email='maintainers@quad-bg-sim.org',
    description=(
        'Bond-graph engine, walking-robot models (leg, bipeds, planar and 3D '
        'quadruped) and the real-time simulator node.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'equations = quad_bg_sim.cli.equations:main',
            'simulate = quad_bg_sim.cli.simulate:main',
            'sim = quad_bg_sim.nodes.sim_node:main',
            'bringup = quad_bg_sim.cli.bringup:main',
            'sweep = quad_bg_sim.cli.sweep:main',
            'optimise = quad_bg_sim.cli.optimise:main',
        ],
    },
)
