"""Setup for the rail_sim ament_python package (also pip-installable)."""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'rail_sim'


def _data(sub: str, pattern: str = '*'):
    files = [f for f in glob(os.path.join(sub, '**', pattern), recursive=True) if os.path.isfile(f)]
    out = {}
    for f in files:
        out.setdefault(os.path.join('share', package_name, os.path.dirname(f)), []).append(f)
    return list(out.items())


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*', 'data/**/*']},
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + _data('config') + _data('models'),
    install_requires=['numpy', 'scipy', 'numba', 'pyyaml', 'h5py', 'tqdm', 'threadpoolctl'],
    zip_safe=False,
    maintainer='railmon maintainers',
    maintainer_email='maintainers@railmon.dev',
    description='Coupled vehicle / slab-track dynamics simulator (library and streaming node).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'simulator = rail_sim.simulator_node:main',
        ],
    },
)
