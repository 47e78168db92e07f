from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_gait'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad_bg_sim maintainers',
    maintainer_email='maintainers@quad-bg-sim.org',
    description=(
        'Gait schedules (quartic joint-angle references), the joint servo and '
        'gait nodes publishing per-leg motor current commands.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'schedule = quad_gait.cli.schedule:main',
            'gait = quad_gait.nodes.gait_node:main',
            'trot = quad_gait.nodes.gait_node:trot_main',
            'pace = quad_gait.nodes.gait_node:pace_main',
            'bound = quad_gait.nodes.gait_node:bound_main',
            'amble = quad_gait.nodes.gait_node:amble_main',
            'walk = quad_gait.nodes.gait_node:walk_main',
        ],
    },
)
