# Jupyter Book 1.x configuration. book/_config.yml is a symbolic link to this file, so that
# `jupyter-book build book/` works from the repository's top level.
title: "cvib-book: identifying and damping a vibrating robot end-effector"
author: the cvib-book contributors
copyright: "2026"
only_build_toc_files: true
exclude_patterns: [_build, _generated, _ext, "**.ipynb_checkpoints", "README.md", conftest.py]

execute:
  # The build renders the outputs committed in the notebooks and does not execute them
  # again: `pytest` (nbval) has just re-executed every notebook and checked that a fresh run
  # reproduces those outputs (printed numbers, tables, glued values and figures), so CI
  # executes each notebook once. After changing a notebook, re-execute it in place
  # (`jupyter nbconvert --to notebook --execute --inplace book/NN.ipynb`); pages that opt in
  # with `mystnb: execution_mode: force` (the status page) are executed by the build.
  execute_notebooks: "off"
  timeout: 300
  allow_errors: false

parse:
  myst_enable_extensions:
    - amsmath
    - dollarmath
    - colon_fence
    - deflist
    - substitution

bibtex_bibfiles:
  - references.bib

# No repository, launch (Binder, Colab) or issues buttons: the project's public address is not
# recorded anywhere in this repository, and a button to a guessed one leads nowhere. Add
# `repository: url:` and `launch_buttons:` here once the repository is published.

html:
  home_page_in_navbar: true
  # Every page's footer: the licences (text and figures CC BY 4.0, code BSD-3-Clause) and how
  # to cite; tests/test_release.py checks it against CITATION.cff and cvib.__version__
  extra_footer: >-
    <p class="cvib-licence">Text and figures:
    <a href="https://creativecommons.org/licenses/by/4.0/">CC BY 4.0</a>
    (LICENSES/CC-BY-4.0.txt); code, the cvib package and the notebooks' code cells:
    BSD-3-Clause (LICENSE).</p>
    <p class="cvib-citation">Cite as: the cvib-book contributors, <em>cvib-book: an open
    replication of &ldquo;Linear System Identification and Vibration Control of End-Effector
    for Industrial Robots&rdquo;</em>, version 0.1.0, 2026 (CITATION.cff); the replicated
    paper: Appl. Sci. 2020, 10(23), 8537,
    <a href="https://doi.org/10.3390/app10238537">doi:10.3390/app10238537</a>.</p>

sphinx:
  extra_extensions:
    - sphinx_exercise
    # MathJax 3 served from the build itself (_static/mathjax): pages typeset offline
    - sphinx-mathjax-offline
    - sphinx.ext.autodoc
    - numpydoc
  local_extensions:
    cvib_apidoc: _ext
    cvib_pages: _ext
  config:
    # no widget JavaScript (require.js, the widget manager) from a CDN: the static pages
    # have no kernel, so no live widget can run on them (cvib.static_explorers' operable
    # figures, plain HTML with a small inline script, stand in)
    nb_ipywidgets_js: {}
    # cvib.report.table objects carry a MyST {table} (caption, label, units) as text/markdown
    nb_render_markdown_format: myst
    nb_mime_priority_overrides: [["html", "text/markdown", 5]]
    # API reference (book/api.md): numpydoc docstrings, no network (no intersphinx)
    autodoc_typehints: none
    autodoc_member_order: bysource
    numpydoc_show_class_members: false
    numpydoc_class_members_toctree: false
    numpydoc_xref_param_type: false
    # third-party names stay plain text (no intersphinx: the build has no network)
    nitpick_ignore_regex:
      - ["py:.*", "(numpy|np|scipy|control|pandas|pd|matplotlib|joblib|ipywidgets|dask|threadpoolctl)\\..*"]
    nb_execution_raise_on_error: true
    nb_execution_show_tb: true
    bibtex_reference_style: label
    numfig: true
    html_show_copyright: true
