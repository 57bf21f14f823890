## rosdoc2 configuration (exported in package.xml): the documentation is the Sphinx project
## in docs/ (MyST Markdown, its own conf.py), not rosdoc2's default doc/ layout.
type: 'rosdoc2 config'
version: 1

---

settings: {
    ## A Python package: no C/C++ API to extract.
    never_run_doxygen: true,
    ## The pages document the nodes and the Python API by hand; no generated API pages
    ## outside the table of contents.
    never_run_sphinx_apidoc: true,
}
builders:
    - sphinx: {
        name: 'quad_attitude_sim',
        ## At the root of the package's documentation (rosdoc2 0.2 needs it stated).
        output_dir: '',
        ## The Sphinx project (conf.py, index.md and every page) lives in docs/.
        sphinx_sourcedir: 'docs/',
      }
