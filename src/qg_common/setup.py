from glob import glob

from setuptools import find_packages, setup

package_name = 'qg_common'

# colcon (ament_python) and pip both build this file; the metadata is setup()'s, not PEP 621's,
# because colcon's ament_python build reads setup.py. The scenario files and the friction
# tables they name are package data (qg_common/scenarios/, found with importlib.resources) and
# stay in share/qg_common/scenarios for the ament install.
setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']) + ['qg_common.scenarios',
                                                'qg_common.scenarios.friction_tables'],
    package_dir={'qg_common.scenarios': 'scenarios'},
    package_data={'qg_common.scenarios': ['*.yaml'],
                  'qg_common.scenarios.friction_tables': ['*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', glob('scenarios/*.yaml')),
        ('share/' + package_name + '/scenarios/friction_tables', glob('scenarios/friction_tables/*')),
    ],
    python_requires='>=3.10',
    install_requires=['PyYAML>=6.0'],
    zip_safe=False,
    maintainer='qg developers',
    maintainer_email='qg@example.com',
    description='What every qg node shares: scenario schema and files, topics, QoS, node runner, errors.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
