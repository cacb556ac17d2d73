from setuptools import find_packages, setup

package_name = 'qg_tuner'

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
    description='Offline tuner of the injected step, friction identification and time offset.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'tune = qg_tuner.cli:main',
            'identify = qg_tuner.identify_cli:main',
        ],
    },
)
