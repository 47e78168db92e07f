from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_msgs_tools'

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
        'Recorder to rosbag2-compatible MCAP, crash repair, replay, bag info '
        'and offline gait comparison.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'record = quad_msgs_tools.cli.record:main',
            'play = quad_msgs_tools.cli.play:main',
            'info = quad_msgs_tools.cli.info:main',
            'repair = quad_msgs_tools.cli.repair:main',
            'compare = quad_msgs_tools.cli.compare:main',
            'animate = quad_msgs_tools.cli.animate:main',
            'live = quad_msgs_tools.cli.live:main',
        ],
    },
)
