# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Install the twbmr_ros ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'twbmr_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.rviz')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='twbmr_ros maintainers',
    maintainer_email='maintainers@twbmr-ros.org',
    description='Exact Kim & Kwon (2015) two-wheeled balancing robot: simulator and controller.',
    license='Apache-2.0',
    # gym: the Gymnasium environments (twbmr_ros.gym); kernel: the compiled batch kernel
    # (backend numba).  The nodes never import either.
    extras_require={'test': ['pytest', 'mcap', 'sympy'],
                    'gym': ['gymnasium>=1.0,<2', 'moviepy>=2.1'],
                    'kernel': ['numba>=0.58'],
                    # sweep --workers/--scheduler; 2023.12 is Ubuntu 24.04's python3-dask
                    'dask': ['dask[distributed]>=2023.12'],
                    # make docs: the Sphinx site in doc/ (pinned in requirements-docs.txt)
                    'docs': ['sphinx>=9.0', 'myst-parser>=5.0'],
                    # sweep's progress bar on a terminal (4.66 is Ubuntu 24.04's python3-tqdm)
                    'progress': ['tqdm>=4.66'],
                    # benchmark: the processes' CPU times (5.9 is Ubuntu 24.04's python3-psutil)
                    'bench': ['psutil>=5.9'],
                    # view: the page in the browser (twbmr_ros.view; the nodes never import it)
                    'view': ['viser>=1.1', 'yourdfpy>=0.0.60']},
    entry_points={
        'console_scripts': [
            'simulator = twbmr_ros.nodes.simulator:main',
            'controller = twbmr_ros.nodes.controller:main',
            'drive = twbmr_ros.apps.drive:main',
            'reproduce_paper = twbmr_ros.apps.reproduce_paper:main',
            'sweep = twbmr_ros.apps.sweep:main',
            'record = twbmr_ros.apps.record:main',
            'urdf = twbmr_ros.apps.urdf:main',
            'identify = twbmr_ros.apps.identify:main',
            'benchmark = twbmr_ros.apps.benchmark:main',
            'view = twbmr_ros.apps.view:main',
        ],
    },
)
