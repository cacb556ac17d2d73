from setuptools import find_packages, setup

package_name = 'qg_stack'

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
    maintainer='qg developers',
    maintainer_email='qg@example.com',
    description='The qg graph put together: one graph run, the cases of run_stack, the sweep, '
                'the in-process closed loop.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'run_stack = qg_stack.run_stack:console_main',
            'sweep = qg_stack.sweep_cli:main',
        ],
    },
)
